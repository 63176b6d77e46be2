package com.kuka.common;

/**
 * Unchecked exception of Sunrise's thread helpers (public signature): {@link ThreadUtil#milliSleep}
 * throws it when the sleeping thread is interrupted, after setting the interrupt flag again.
 * Behavioural stub (plain Java), so the dry run takes the robot's interrupt path.
 */
public class ThreadInterruptedException extends RuntimeException {
    private static final long serialVersionUID = 1L;

    public ThreadInterruptedException() {
        super();
    }

    public ThreadInterruptedException(String message) {
        super(message);
    }

    public ThreadInterruptedException(Throwable cause) {
        super(cause);
    }

    public ThreadInterruptedException(String message, Throwable cause) {
        super(message, cause);
    }

    /** Sets the current thread's interrupt flag again and throws. */
    public static void interruptAndThrow(InterruptedException cause) {
        Thread.currentThread().interrupt();
        throw new ThreadInterruptedException(cause);
    }

    /** Throws (leaving the flag set) when the current thread is interrupted. */
    public static void checkInterrupted() {
        if (Thread.currentThread().isInterrupted()) {
            throw new ThreadInterruptedException("detected thread interrupt");
        }
    }
}
