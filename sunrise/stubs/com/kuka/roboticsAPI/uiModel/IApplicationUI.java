package com.kuka.roboticsAPI.uiModel;

public interface IApplicationUI {
    /** Shows a modal dialog on the smartPAD; returns the index of the button pressed. */
    int displayModalDialog(ApplicationDialogType type, String message, String... buttons);
}
