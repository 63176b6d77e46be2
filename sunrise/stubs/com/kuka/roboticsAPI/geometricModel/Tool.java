package com.kuka.roboticsAPI.geometricModel;

public class Tool extends PhysicalObject {
    public Tool(String name) { throw new UnsupportedOperationException("compile-only stub"); }
}
