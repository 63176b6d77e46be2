package com.kuka.connectivity.fastRobotInterface;

public class FRIChannelInformation {
    public enum FRISessionState { IDLE, MONITORING_WAIT, MONITORING_READY, COMMANDING_WAIT, COMMANDING_ACTIVE }
    public FRISessionState getFRISessionState() { throw new UnsupportedOperationException("compile-only stub"); }
    /** The real return type is an enum the application never names (used as Object). */
    public Object getQuality() { throw new UnsupportedOperationException("compile-only stub"); }
}
