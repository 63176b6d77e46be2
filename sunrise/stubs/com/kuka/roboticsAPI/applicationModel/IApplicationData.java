package com.kuka.roboticsAPI.applicationModel;

import com.kuka.roboticsAPI.geometricModel.ObjectFrame;
import com.kuka.roboticsAPI.persistenceModel.processDataModel.IProcessData;

public interface IApplicationData {
    ObjectFrame getFrame(String path);

    /** The frame, or null when the application data has none at {@code path}. */
    ObjectFrame tryGetFrame(String path);

    IProcessData getProcessData(String id);

    /** The entry, or null when it is not defined. */
    IProcessData tryGetProcessData(String id);
}
