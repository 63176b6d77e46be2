package pegimp.sunrise;

/**
 * The application's FRI monitoring session as the command channel reports it in WELCOME and
 * STATUS (docs/sunrise_protocol.md, section 4.3): opened once, closed exactly once on every exit
 * path, and a failure to open is a reported state ("error" with the reason), never a reason to
 * stop serving trials (FRI is monitoring only). Plain Java; the Sunrise session and the dry
 * run's simulated one plug in through {@link Opener}.
 */
public final class FriReport {

    /** An open FRI session. */
    public interface Session {
        /** Wait up to {@code seconds} for the PC's replies; false when none came in time. */
        boolean await(int seconds) throws Exception;

        /** The controller's session state, e.g. "MONITORING_READY". */
        String state();

        /** The controller's connection quality, e.g. "GOOD". */
        String quality();

        void close();
    }

    /** Opens a session with the checked settings; throws when it cannot. */
    public interface Opener {
        Session open(FriSettings settings) throws Exception;
    }

    static final String NONE = "none";
    static final String OPENING = "opening";
    static final String CLOSED = "closed";
    static final String ERROR = "error";
    private static final String[] CONTROLLER_STATES = {"idle", "monitoring_wait",
        "monitoring_ready", "commanding_wait", "commanding_active"};
    private static final String[] QUALITIES = {"poor", "fair", "good", "excellent"};

    private final FriSettings settings;
    private Session session;
    private String fixedState;
    private String reason = "";
    private boolean closed;

    /** {@code settings} null: FRI is not configured (state "none"). */
    public FriReport(FriSettings settings) {
        this.settings = settings;
        this.fixedState = settings == null ? NONE : OPENING;
    }

    /**
     * Opens the session and waits up to {@link FriSettings#AWAIT_SECONDS} for the PC. Never
     * throws: a failure (also a missing FRI library on the controller) becomes state "error".
     * A PC that does not answer yet is logged, not fatal: the session stays open.
     */
    public void open(Opener opener, TrialServer.Log log) {
        synchronized (this) {
            if (settings == null || closed) {
                return;
            }
        }
        Session opened;
        try {
            opened = opener.open(settings);
        } catch (Exception e) {
            fail("FRI session could not be opened: " + e, log);
            return;
        } catch (LinkageError e) {
            fail("FRI is not available on this controller: " + e, log);
            return;
        }
        boolean closedMeanwhile;
        synchronized (this) {
            closedMeanwhile = closed;
            if (!closedMeanwhile) {
                session = opened;
                fixedState = null;
            }
        }
        if (closedMeanwhile) {
            closeQuietly(opened);
            return;
        }
        try {
            if (opened.await(FriSettings.AWAIT_SECONDS)) {
                log.info("FRI session " + fields());
            } else {
                log.warn("FRI: no replies from " + settings.clientIp + " within "
                        + FriSettings.AWAIT_SECONDS + " s (session stays open): " + fields());
            }
        } catch (Exception e) {
            fail("FRI session failed while waiting for the PC: " + e, log);
        }
    }

    private void fail(String why, TrialServer.Log log) {
        Session failed;
        synchronized (this) {
            failed = session;
            session = null;
            if (!closed) {
                fixedState = ERROR;
                reason = why;
            }
        }
        if (failed != null) {
            closeQuietly(failed);
        }
        log.warn(why + " (trials run without FRI monitoring)");
    }

    /**
     * The FRI block of WELCOME and STATUS: {@code <state> <client> <period_ms> <quality>},
     * then the reason when there is one.
     */
    public synchronized String fields() {
        String state = fixedState;
        String quality = "-";
        String detail = reason;
        if (state == null) {
            try {
                state = known(session.state(), CONTROLLER_STATES);
                quality = known(session.quality(), QUALITIES);
                if (state == null) {
                    state = ERROR;
                    detail = "unknown session state '" + Protocol.text(session.state()) + "'";
                }
            } catch (RuntimeException e) {
                state = ERROR;
                detail = "FRI state query failed: " + e;
            }
            if (quality == null) {
                quality = "-";
            }
        }
        String line = state + " " + (settings == null ? "-" : settings.clientIp + ":"
                + settings.portOnRemote) + " " + (settings == null ? 0 : settings.sendPeriodMs)
                + " " + quality;
        String text = Protocol.text(detail);
        return text.length() > 0 ? line + " " + text : line;
    }

    private static String known(String value, String[] names) {
        String lower = String.valueOf(value).toLowerCase(java.util.Locale.ROOT);
        for (String name : names) {
            if (name.equals(lower)) {
                return name;
            }
        }
        return null;
    }

    /** Closes the session once; true only for the call that closed an opened session. */
    public boolean close() {
        Session open;
        synchronized (this) {
            if (closed) {
                return false;
            }
            closed = true;
            open = session;
            session = null;
            if (settings != null && !ERROR.equals(fixedState)) {
                fixedState = CLOSED;
            }
        }
        if (open == null) {
            return false;
        }
        closeQuietly(open);
        return true;
    }

    private static void closeQuietly(Session open) {
        try {
            open.close();
        } catch (RuntimeException e) {
            // already closed by the controller (e.g. after a connection loss)
        }
    }
}
