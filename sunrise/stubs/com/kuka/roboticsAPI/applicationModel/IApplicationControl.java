package com.kuka.roboticsAPI.applicationModel;

import com.kuka.roboticsAPI.motionModel.IErrorHandler;

/** Return type of getApplicationControl(); its name is not used by the application. */
public interface IApplicationControl {
    void registerMoveAsyncErrorHandler(IErrorHandler handler);
}
