package pegimp.sunrise;

/**
 * The robot application's own limits, in one place. They hold whatever the PC sends; the
 * values equal the PC side's ({@code ROBOT_LIMITS} in pegimp_ros/robot/sunrise/protocol.py,
 * compared by test/test_sunrise_java.py) and {@link #check()} runs at start-up.
 */
public final class RobotLimits {

    /** Largest trial time the robot accepts in RUN, s. */
    public static final double MAX_TRIAL_TIMEOUT_S = 3600.0;
    /** Resultant external force at the TCP that stops any motion of a trial, N. */
    public static final double MAX_FORCE_N = 80.0;
    /** Workspace box around the start pose (TCP after the ptp to q0): half width in x/y, mm. */
    public static final double WORKSPACE_XY_MM = 100.0;
    /** Workspace box: how far below the start pose the TCP may go, mm. */
    public static final double WORKSPACE_DOWN_MM = 200.0;
    /** Workspace box: how far above the start pose the TCP may go, mm. */
    public static final double WORKSPACE_UP_MM = 10.0;
    /** Longest retreat: the lift moves back up by what the trial moved down, at most this, mm. */
    public static final double MAX_LIFT_MM = 175.0;
    /** Time limit of the lift, s (it runs after the trial time, also after an abort). */
    public static final double LIFT_TIMEOUT_S = 30.0;

    private RobotLimits() {
    }

    /**
     * Check the limits against the motion table; throws if a planned motion could not run
     * inside them (called at start-up by the application and the dry run).
     */
    public static void check() {
        require(TrialSequence.CONTACT_FORCE_N < MAX_FORCE_N, "contact break below MAX_FORCE_N");
        require(TrialSequence.INSERT_FORCE_N < MAX_FORCE_N, "insert break below MAX_FORCE_N");
        double planned = TrialSequence.APPROACH_MM + TrialSequence.SLIDE_MM[2]
                + TrialSequence.ALIGN_LOWER_MM + TrialSequence.INSERT_MM;
        require(-planned > -WORKSPACE_DOWN_MM, "planned descent inside the workspace box");
        require(Math.abs(TrialSequence.SLIDE_MM[0]) < WORKSPACE_XY_MM
                && Math.abs(TrialSequence.SLIDE_MM[1]) < WORKSPACE_XY_MM,
                "slide inside the workspace box");
        require(MAX_LIFT_MM >= WORKSPACE_DOWN_MM - 25.0 && MAX_LIFT_MM > 0.0,
                "the lift can bring the TCP back from the bottom of the box");
        require(LIFT_TIMEOUT_S > 0.0, "a positive lift time limit");
    }

    private static void require(boolean condition, String what) {
        if (!condition) {
            throw new IllegalStateException("robot limits inconsistent: " + what);
        }
    }
}
