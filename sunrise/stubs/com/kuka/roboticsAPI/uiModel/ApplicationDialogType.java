package com.kuka.roboticsAPI.uiModel;

public enum ApplicationDialogType {
    INFORMATION, QUESTION, WARNING, ERROR
}
