package com.kuka.connectivity.fastRobotInterface;

import com.kuka.roboticsAPI.deviceModel.Device;

public class FRIConfiguration {
    public static FRIConfiguration createRemoteConfiguration(Device device, String hostName) { throw new UnsupportedOperationException("compile-only stub"); }
    public void setSendPeriodMilliSec(int sendPeriod) { throw new UnsupportedOperationException("compile-only stub"); }
    public int getSendPeriodMilliSec() { throw new UnsupportedOperationException("compile-only stub"); }
    public void setReceiveMultiplier(int receiveMultiplier) { throw new UnsupportedOperationException("compile-only stub"); }
    public int getReceiveMultiplier() { throw new UnsupportedOperationException("compile-only stub"); }
    public void setPortOnController(int port) { throw new UnsupportedOperationException("compile-only stub"); }
    public void setPortOnRemote(int port) { throw new UnsupportedOperationException("compile-only stub"); }
    public String getHostName() { throw new UnsupportedOperationException("compile-only stub"); }
}
