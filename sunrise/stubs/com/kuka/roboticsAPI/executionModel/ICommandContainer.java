package com.kuka.roboticsAPI.executionModel;

public interface ICommandContainer extends IExecutionContainer {
}
