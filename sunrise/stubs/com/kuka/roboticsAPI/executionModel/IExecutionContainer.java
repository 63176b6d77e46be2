package com.kuka.roboticsAPI.executionModel;

/** What a started command reports (the methods the application uses). */
public interface IExecutionContainer {
    void cancel();

    boolean isFinished();

    /** True once the command failed; set before {@link #isFinished()} turns true. */
    boolean hasError();

    String getErrorMessage();

    IFiredConditionInfo getFiredBreakConditionInfo();
}
