package pegimp.sunrise;

import java.util.Map;

import com.kuka.roboticsAPI.executionModel.IFiredConditionInfo;
import com.kuka.roboticsAPI.motionModel.IMotionContainer;

/**
 * One queued Sunrise motion as {@link TrialSequence} polls it. The container itself is asked
 * for an error first: Sunrise marks a failed container ({@code hasError()}) before it releases
 * {@code isFinished()}, while the move-async error handler runs later on another thread, so a
 * poll that relied on the handler alone could see "finished, no error". The handler's records
 * ({@code failures}) add what the container cannot say: that it was cancelled because another
 * motion failed, or that a motion of this trial failed at all.
 */
final class SunriseMotion implements TrialSequence.Motion {
    private final IMotionContainer container;
    private final Map<IMotionContainer, String> failures;

    SunriseMotion(IMotionContainer container, Map<IMotionContainer, String> failures) {
        this.container = container;
        this.failures = failures;
    }

    @Override
    public boolean isFinished() {
        return container.isFinished();
    }

    @Override
    public String error() {
        if (container.hasError()) {
            String message = container.getErrorMessage();
            return message == null || message.length() == 0 ? "motion failed" : message;
        }
        String own = failures.get(container);
        if (own != null) {
            return own;
        }
        synchronized (failures) {
            // Any failure of this trial stops it, also one reported late.
            return failures.isEmpty() ? null : failures.values().iterator().next();
        }
    }

    @Override
    public void cancel() {
        container.cancel();
    }

    @Override
    public String firedBreak() {
        IFiredConditionInfo info = container.getFiredBreakConditionInfo();
        return info == null ? null : String.valueOf(info);
    }
}
