package com.kuka.roboticsAPI.geometricModel;

import com.kuka.roboticsAPI.motionModel.IMotion;
import com.kuka.roboticsAPI.motionModel.IMotionContainer;

/** Tools, workpieces and devices: they have a default motion frame and can be moved. */
public class PhysicalObject extends SpatialObject {
    public ObjectFrame getDefaultMotionFrame() { throw new UnsupportedOperationException("compile-only stub"); }
    public IMotionContainer move(IMotion motion) { throw new UnsupportedOperationException("compile-only stub"); }
    public IMotionContainer moveAsync(IMotion motion) { throw new UnsupportedOperationException("compile-only stub"); }
}
