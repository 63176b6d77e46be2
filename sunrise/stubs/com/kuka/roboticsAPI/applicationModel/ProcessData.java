package com.kuka.roboticsAPI.applicationModel;

/** Return type of getProcessData(id); its name is not used by the application. */
public class ProcessData {
    public <T> T getValue() { throw new UnsupportedOperationException("compile-only stub"); }
}
