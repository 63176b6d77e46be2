package com.kuka.roboticsAPI.applicationModel;

import com.kuka.roboticsAPI.uiModel.IApplicationUI;

public abstract class RoboticsAPIApplication {
    public void initialize() { }
    public abstract void run() throws Exception;
    public void dispose() { }
    public IApplicationData getApplicationData() { throw new UnsupportedOperationException("compile-only stub"); }
    public IApplicationControl getApplicationControl() { throw new UnsupportedOperationException("compile-only stub"); }
    public IApplicationUI getApplicationUI() { throw new UnsupportedOperationException("compile-only stub"); }
}
