package com.kuka.roboticsAPI.deviceModel;

public abstract class Device {
}
