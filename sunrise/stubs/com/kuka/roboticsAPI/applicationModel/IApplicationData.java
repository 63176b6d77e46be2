package com.kuka.roboticsAPI.applicationModel;

import com.kuka.roboticsAPI.geometricModel.ObjectFrame;

public interface IApplicationData {
    ObjectFrame getFrame(String path);
    ProcessData getProcessData(String id);
}
