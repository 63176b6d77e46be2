package com.kuka.roboticsAPI.geometricModel;

public class SpatialObject extends SceneGraphObject {
    public void attachTo(ObjectFrame parent) { throw new UnsupportedOperationException("compile-only stub"); }
}
