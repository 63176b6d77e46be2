package com.kuka.roboticsAPI.deviceModel;

import com.kuka.roboticsAPI.geometricModel.PhysicalObject;

public abstract class Device extends PhysicalObject {
}
