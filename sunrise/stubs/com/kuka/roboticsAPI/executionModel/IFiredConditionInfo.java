package com.kuka.roboticsAPI.executionModel;

/** Only the type is used (null check and toString); package as imported by public apps. */
public interface IFiredConditionInfo {
}
