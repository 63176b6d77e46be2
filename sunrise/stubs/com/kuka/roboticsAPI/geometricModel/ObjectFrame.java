package com.kuka.roboticsAPI.geometricModel;

import com.kuka.roboticsAPI.motionModel.IMotion;
import com.kuka.roboticsAPI.motionModel.IMotionContainer;

/** A named frame of a scene graph object; a tool's frame can be moved itself. */
public class ObjectFrame extends AbstractFrame {
    public ObjectFrame getFrame(String path) { throw new UnsupportedOperationException("compile-only stub"); }
    public IMotionContainer move(IMotion motion) { throw new UnsupportedOperationException("compile-only stub"); }
    public IMotionContainer moveAsync(IMotion motion) { throw new UnsupportedOperationException("compile-only stub"); }
}
