package com.kuka.roboticsAPI.geometricModel;

import com.kuka.roboticsAPI.geometricModel.math.Transformation;

public abstract class AbstractFrame {
    public String getName() { throw new UnsupportedOperationException("compile-only stub"); }
    public Transformation getTransformationFromParent() { throw new UnsupportedOperationException("compile-only stub"); }
}
