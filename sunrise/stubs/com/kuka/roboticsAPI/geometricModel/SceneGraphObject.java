package com.kuka.roboticsAPI.geometricModel;

/** Root of the scene graph classes: objects with named frames. */
public abstract class SceneGraphObject {
    public ObjectFrame getFrame(String path) { throw new UnsupportedOperationException("compile-only stub"); }
}
