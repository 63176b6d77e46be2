package com.kuka.roboticsAPI.deviceModel;

import com.kuka.roboticsAPI.geometricModel.AbstractFrame;
import com.kuka.roboticsAPI.sensorModel.ForceSensorData;

public abstract class LBR extends Robot {
    public ForceSensorData getExternalForceTorque(AbstractFrame measureFrame,
                                                  AbstractFrame orientationFrame) { throw new UnsupportedOperationException("compile-only stub"); }
}
