package com.kuka.roboticsAPI.motionModel;

/** Holds the position for a time; no velocity modifiers (it is not a {@link RobotMotion}). */
public final class PositionHold extends KROSMotion<PositionHold> {
}
