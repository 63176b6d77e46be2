package com.kuka.roboticsAPI.motionModel;

import java.util.List;

import com.kuka.roboticsAPI.deviceModel.Device;

public interface IErrorHandler {
    ErrorHandlingAction handleError(Device device, IMotionContainer failedContainer,
                                    List<IMotionContainer> canceledContainers);
}
