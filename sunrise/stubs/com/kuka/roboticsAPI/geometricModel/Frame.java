package com.kuka.roboticsAPI.geometricModel;

public class Frame extends AbstractFrame {
    public double getX() { throw new UnsupportedOperationException("compile-only stub"); }
    public double getY() { throw new UnsupportedOperationException("compile-only stub"); }
    public double getZ() { throw new UnsupportedOperationException("compile-only stub"); }
}
