package com.kuka.roboticsAPI.motionModel;

import com.kuka.roboticsAPI.conditionModel.ICondition;
import com.kuka.roboticsAPI.motionModel.controlModeModel.IMotionControlMode;

/** Modifiers every motion has (the real hierarchy has more levels in between). */
public abstract class KROSMotion<T extends KROSMotion<T>> implements IMotion {
    public T setMode(IMotionControlMode mode) { throw new UnsupportedOperationException("compile-only stub"); }
    public T breakWhen(ICondition condition) { throw new UnsupportedOperationException("compile-only stub"); }
}
