package com.kuka.connectivity.fastRobotInterface;

import java.util.concurrent.TimeUnit;
import java.util.concurrent.TimeoutException;

public class FRISession {
    public FRISession(FRIConfiguration configuration) { throw new UnsupportedOperationException("compile-only stub"); }
    public void await(long timeout, TimeUnit unit) throws TimeoutException { throw new UnsupportedOperationException("compile-only stub"); }
    public FRIChannelInformation getFRIChannelInformation() { throw new UnsupportedOperationException("compile-only stub"); }
    public void close() { throw new UnsupportedOperationException("compile-only stub"); }
}
