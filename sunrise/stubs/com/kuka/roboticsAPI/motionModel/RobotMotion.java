package com.kuka.roboticsAPI.motionModel;

/** Modifiers of robot motions (ptp, lin, ...): velocity lives here, not on {@link PositionHold}. */
public abstract class RobotMotion<T extends KROSMotion<T>> extends KROSMotion<T> {
    public final T setJointVelocityRel(double value) { throw new UnsupportedOperationException("compile-only stub"); }
}
