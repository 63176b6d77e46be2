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
final class FriMonitoringSession implements FriReport.Session {
    private final FRISession session;

    private FriMonitoringSession(FRISession session) {
        this.session = session;
    }

    /** Opens the session (monitoring only: no overlay is ever added); throws when it cannot. */
    static FriMonitoringSession open(LBR lbr, FriSettings settings, TrialServer.Log log) {
        FRIConfiguration configuration =
                FRIConfiguration.createRemoteConfiguration(lbr, settings.clientIp);
        configuration.setSendPeriodMilliSec(settings.sendPeriodMs);
        configuration.setReceiveMultiplier(1);
        configuration.setPortOnRemote(settings.portOnRemote);
        configuration.setPortOnController(settings.portOnController);
        log.info("pegimp " + settings);
        return new FriMonitoringSession(new FRISession(configuration));
    }

    @Override
    public boolean await(int seconds) {
        try {
            session.await(seconds, TimeUnit.SECONDS);
            return true;
        } catch (TimeoutException e) {
            return false;
        }
    }

    @Override
    public String state() {
        return String.valueOf(channel().getFRISessionState());
    }

    @Override
    public String quality() {
        return String.valueOf(channel().getQuality());
    }

    private FRIChannelInformation channel() {
        return session.getFRIChannelInformation();
    }

    @Override
    public void close() {
        try {
            session.close();
        } catch (IllegalStateException e) {
            // already closed by the controller (e.g. after a connection loss)
        }
    }
}
