package com.kuka.roboticsAPI.motionModel;

public final class PTP extends RobotMotion<PTP> {
}
