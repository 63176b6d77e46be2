package com.kuka.roboticsAPI.deviceModel;

import com.kuka.roboticsAPI.geometricModel.Frame;
import com.kuka.roboticsAPI.geometricModel.ObjectFrame;

/** The real class sits below MovableDevice; the methods the application uses are here. */
public abstract class Robot extends Device {
    public ObjectFrame getFlange() { throw new UnsupportedOperationException("compile-only stub"); }
    public final Frame getCurrentCartesianPosition(ObjectFrame measureFrame) { throw new UnsupportedOperationException("compile-only stub"); }
}
