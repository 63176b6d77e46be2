package com.kuka.roboticsAPI.motionModel;

public enum ErrorHandlingAction {
    Ignore, PauseMotion, EndApplication
}
