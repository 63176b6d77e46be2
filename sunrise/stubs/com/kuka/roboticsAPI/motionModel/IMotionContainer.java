package com.kuka.roboticsAPI.motionModel;

import com.kuka.roboticsAPI.executionModel.ICommandContainer;

public interface IMotionContainer extends ICommandContainer {
    void cancel();
}
