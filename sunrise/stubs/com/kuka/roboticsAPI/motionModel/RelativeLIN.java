package com.kuka.roboticsAPI.motionModel;

public final class RelativeLIN extends RobotMotion<RelativeLIN> {
}
