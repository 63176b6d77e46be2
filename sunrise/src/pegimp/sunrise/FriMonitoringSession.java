package pegimp.sunrise;

import java.util.concurrent.TimeUnit;
import java.util.concurrent.TimeoutException;

import com.kuka.connectivity.fastRobotInterface.FRIChannelInformation;
import com.kuka.connectivity.fastRobotInterface.FRIConfiguration;
import com.kuka.connectivity.fastRobotInterface.FRISession;
import com.kuka.roboticsAPI.deviceModel.LBR;

/**
 * An FRI session in monitoring mode for the campaign: the controller streams its state to the PC
 * (pegimp's fri_monitor answers); no FRI overlay is ever added, so FRI never commands motion and
 * the trials' impedance motions run as without it.
 *
 * Sunrise 1.x API (com.kuka.connectivity.fastRobotInterface). The release paired with FRI 2.7
 * renames it: {@code lbr.getCapability(IFriMonitoring.class)}, then
 * {@code createFriConfiguration(lbr, clientIp)} and {@code createFriSession(configuration)}
 * (com.kuka.fri.api.monitoring); the calls below map one to one.
 */
final class FriMonitoringSession {
    private final FRISession session;
    private boolean closed;

    private FriMonitoringSession(FRISession session) {
        this.session = session;
    }

    /**
     * Opens the session and waits up to {@link FriSettings#AWAIT_SECONDS} for the PC's replies.
     * A PC that does not answer yet is logged, not fatal: the session stays open and the PC may
     * start its monitor later.
     */
    static FriMonitoringSession open(LBR lbr, FriSettings settings, TrialServer.Log log) {
        FRIConfiguration configuration =
                FRIConfiguration.createRemoteConfiguration(lbr, settings.clientIp);
        configuration.setSendPeriodMilliSec(settings.sendPeriodMs);
        configuration.setReceiveMultiplier(1);
        configuration.setPortOnRemote(settings.portOnRemote);
        configuration.setPortOnController(settings.portOnController);
        FriMonitoringSession opened = new FriMonitoringSession(new FRISession(configuration));
        log.info("pegimp " + settings);
        try {
            opened.session.await(FriSettings.AWAIT_SECONDS, TimeUnit.SECONDS);
            log.info("FRI session " + opened.state());
        } catch (TimeoutException e) {
            log.warn("FRI: no replies from " + settings.clientIp + " within "
                    + FriSettings.AWAIT_SECONDS + " s (session stays open): " + opened.state());
        }
        return opened;
    }

    /** Session state and quality, e.g. "MONITORING_READY quality GOOD"; "closed" after close. */
    synchronized String state() {
        if (closed) {
            return "closed";
        }
        try {
            FRIChannelInformation channel = session.getFRIChannelInformation();
            return channel.getFRISessionState() + " quality " + channel.getQuality();
        } catch (RuntimeException e) {
            return "unknown (" + e.getMessage() + ")";
        }
    }

    /** Closes the session once; true only for the call that closed it. */
    synchronized boolean close() {
        if (closed) {
            return false;
        }
        closed = true;
        try {
            session.close();
        } catch (IllegalStateException e) {
            // already closed by the controller (e.g. after a connection loss)
        }
        return true;
    }
}
