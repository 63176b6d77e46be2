"""FRI (KUKA Fast Robot Interface) state monitoring, free of ROS.

:mod:`.codec` encodes and decodes the FRI datagrams of FRI 1.x, 2.5 and 2.7 with the
``protobuf`` package; :mod:`.monitor` answers the controller's monitoring messages in its own
thread; :mod:`.fake_robot` plays the controller side for tests and demos; :mod:`.wrench`
estimates the flange wrench from external joint torques when the controller sends none.
"""
