package com.kuka.common;

/**
 * Behavioural stub of Sunrise's sleep helper: sleeps like {@code Thread.sleep} (nothing for
 * {@code millis <= 0}), and an interrupt becomes the unchecked {@link ThreadInterruptedException}
 * with the interrupt flag set again, never a checked {@code InterruptedException}.
 */
public final class ThreadUtil {
    private ThreadUtil() {
    }

    public static void milliSleep(long millis) {
        if (millis > 0) {
            try {
                Thread.sleep(millis);
            } catch (InterruptedException e) {
                ThreadInterruptedException.interruptAndThrow(e);
            }
        }
    }
}
