package com.kuka.roboticsAPI.geometricModel;

public class Tool extends PhysicalObject {
    /** Does nothing (test doubles extend it); the real one creates the tool. */
    public Tool(String name) { }
}
