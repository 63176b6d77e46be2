package com.kuka.roboticsAPI.persistenceModel.processDataModel;

import java.io.Serializable;

/** One process data entry of the application (RoboticsAPI.data.xml). */
public interface IProcessData {
    String getId();

    <T extends Serializable> T getValue();

    void setValue(Serializable value);
}
