package pegimp.sunrise;

import java.io.IOException;
import java.io.InputStream;
import java.io.OutputStream;
import java.net.InetAddress;
import java.net.InetSocketAddress;
import java.net.ServerSocket;
import java.net.Socket;
import java.net.SocketTimeoutException;
import java.security.MessageDigest;
import java.util.ArrayList;
import java.util.List;
import java.util.concurrent.ArrayBlockingQueue;
import java.util.concurrent.CountDownLatch;
import java.util.concurrent.TimeUnit;
import java.util.concurrent.atomic.AtomicBoolean;
import java.util.concurrent.atomic.AtomicReference;

/**
 * TCP server of the pegimp command channel (docs/sunrise_protocol.md): one client at a time,
 * handshake with a shared secret, RUN/ABORT/PING/STATUS, wrench stream, watchdog. Plain Java
 * (no Sunrise API); the motion is delegated to a {@link TrialExecutor}, the FRI session is
 * reported from a {@link FriReport}.
 *
 * <p>Safety rules it keeps: one trial slot for the whole server, owned by the running trial and
 * released exactly once, after its RESULT was written; the PC counts as gone when no complete,
 * valid line arrived for {@code clientTimeoutMs} (a byte trickle does not count) and the
 * running trial is then aborted; no thread ever blocks in a socket write for longer than
 * {@code writeTimeoutMs} (a dedicated writer thread; a stalled write or a full send queue
 * closes the connection and aborts the trial).
 */
public final class TrialServer {

    /** Minimal logging hook (the robot app forwards it to ITaskLogger). */
    public interface Log {
        void info(String message);

        void warn(String message);
    }

    /** Settings of the server; see the protocol document, section 6, for the defaults. */
    public static final class Config {
        /** Address to bind: the controller's own interface address, never a wildcard. */
        public String bindAddress = "127.0.0.1";
        public int port = 30001;
        public String appName = "PegimpTrialServer";
        /** Shared secret the client must send in HELLO (token, 16 to 64 characters). */
        public String secret;
        public long clientTimeoutMs = 5000;
        public long handshakeTimeoutMs = 10000;
        public long writeTimeoutMs = 2000;
        /** The FRI session reported in WELCOME and STATUS (default: FRI not configured). */
        public FriReport fri = new FriReport(null);
        /**
         * True (the default): a trial that ends with a motion error halts the server until
         * {@link TrialServer#resume()} (an operator on the smartPAD); false continues at once.
         */
        public boolean haltOnMotionError = true;
    }

    private static final int POLL_MS = 50;
    private static final int SEND_QUEUE_LINES = 4096;
    private static final int SEND_BUFFER_BYTES = 16384;
    private static final int WRITE_BATCH_BYTES = 8192;

    private final Config config;
    private final byte[] secret;
    private final TrialExecutor executor;
    private final Log log;
    private volatile boolean stopped;
    private volatile Session session;
    /** The one trial slot, across sessions: owned by the running trial, null when free. */
    private final AtomicReference<Trial> slot = new AtomicReference<Trial>();
    private volatile ServerSocket listener;
    /** The resolved address to bind (never a wildcard or multicast address). */
    private final InetAddress bindAddress;
    /** Why the server is halted (every RUN refused until {@link #resume()}), null when not. */
    private volatile String haltedReason;

    /** @throws IllegalArgumentException a bad secret or bind address (one-line message) */
    public TrialServer(Config config, TrialExecutor executor, Log log) {
        String problem = Protocol.checkSecret(config.secret);
        if (problem != null) {
            throw new IllegalArgumentException("pegimp secret: " + problem);
        }
        this.bindAddress = resolveBindAddress(config.bindAddress);
        this.config = config;
        this.secret = Protocol.asciiBytes(config.secret);
        this.executor = executor;
        this.log = log;
    }

    /**
     * The address {@code text} names, refused when it listens on more than one interface
     * (any spelling of the wildcard: {@code 0}, {@code 0.0}, {@code ::0}, {@code ::ffff:0.0.0.0},
     * ...) or is a multicast address, or does not resolve.
     */
    static InetAddress resolveBindAddress(String text) {
        String trimmed = text == null ? "" : text.trim();
        String refused = "bind address must be the controller's own interface address, not '"
                + Protocol.text(trimmed) + "'";
        if (trimmed.length() == 0) {
            throw new IllegalArgumentException(refused + " (empty)");
        }
        InetAddress address;
        try {
            address = InetAddress.getByName(trimmed);
        } catch (IOException e) {
            throw new IllegalArgumentException(refused + " (does not resolve: " + e.getMessage()
                    + ")", e);
        }
        if (address.isAnyLocalAddress() || address.isMulticastAddress()) {
            throw new IllegalArgumentException(refused + " (" + address.getHostAddress()
                    + (address.isAnyLocalAddress() ? ": every interface)" : ": multicast)"));
        }
        return address;
    }

    /** The reason the server is halted, or null when it runs trials. */
    public String haltedReason() {
        return haltedReason;
    }

    /** Refuse every RUN with {@code halted} until {@link #resume()}. */
    public void halt(String reason) {
        haltedReason = Protocol.text(reason).length() == 0 ? "halted" : Protocol.text(reason);
        log.warn("pegimp halted: " + haltedReason + " (resume on the smartPAD)");
    }

    /** End a halt (the operator's decision); returns false when the server was not halted. */
    public boolean resume() {
        String was = haltedReason;
        haltedReason = null;
        if (was != null) {
            log.info("pegimp resumed after: " + was);
        }
        return was != null;
    }

    /** The robot state field of WELCOME and STATUS: {@code ready} or {@code halted}. */
    String robotState() {
        return haltedReason == null ? "ready" : "halted";
    }

    /** Ask {@link #serve()} to return; a running trial is aborted. */
    public void stop() {
        stopped = true;
        Session current = session;
        if (current != null) {
            current.close("server stopping");
        }
    }

    /** The bound port (after {@link #serve()} has bound), for port 0. */
    public int boundPort() {
        ServerSocket socket = listener;
        return socket == null ? -1 : socket.getLocalPort();
    }

    /** True while a trial owns the slot (for tests and the application's status). */
    public boolean trialRunning() {
        return slot.get() != null;
    }

    /** Accept and serve clients until {@link #stop()}. */
    public void serve() throws IOException {
        ServerSocket socket = new ServerSocket();
        socket.setReuseAddress(true);
        socket.bind(new InetSocketAddress(bindAddress, config.port));
        socket.setSoTimeout(POLL_MS * 4);
        listener = socket;
        log.info("pegimp trial server listening on " + bindAddress.getHostAddress() + ":"
                + socket.getLocalPort());
        try {
            while (!stopped) {
                Socket client;
                try {
                    client = socket.accept();
                } catch (SocketTimeoutException e) {
                    continue;
                }
                Session current = session;
                if (current != null && !current.isClosed()) {
                    refuse(client);
                    continue;
                }
                session = new Session(client);
                session.begin();
            }
        } finally {
            socket.close();
            Session current = session;
            if (current != null) {
                current.close("server stopped");
                current.joinQuietly(5000);
            }
            Trial running = slot.get();
            if (running != null) {
                running.joinQuietly(5000);
            }
        }
    }

    private void refuse(Socket client) {
        try {
            client.setSoTimeout(1000);
            OutputStream out = client.getOutputStream();
            out.write(ascii(Protocol.error(0, "busy", "another client is connected")));
            out.flush();
        } catch (IOException e) {
            log.warn("could not refuse second client: " + e);
        } finally {
            closeQuietly(client);
        }
    }

    static byte[] ascii(String line) {
        return Protocol.asciiBytes(line + "\n");
    }

    static void closeQuietly(Socket socket) {
        try {
            socket.close();
        } catch (IOException e) {
            // nothing to do: the socket is gone either way
        }
    }

    /** Reassembles lines from a stream; rejects lines over the limit (protocol section 1). */
    static final class LineReader {
        private final InputStream in;
        private final byte[] line = new byte[Protocol.MAX_LINE_BYTES];
        private final byte[] chunk = new byte[4096];
        private int chunkPos;
        private int chunkLen;
        private int length;
        private boolean discarding;

        LineReader(InputStream in) {
            this.in = in;
        }

        /**
         * Return the next complete line (without newline and one CR), or null when the bytes
         * received so far hold no complete line (a poll timeout or a partial line): the caller
         * checks its deadlines after every call, so a trickle cannot hold it.
         *
         * @throws Protocol.BadLineException line_too_long, once per oversized line
         * @throws IOException on end of stream or a socket error
         */
        String next() throws IOException, Protocol.BadLineException {
            if (chunkPos == chunkLen) {
                int count;
                try {
                    count = in.read(chunk);
                } catch (SocketTimeoutException e) {
                    return null;
                }
                if (count < 0) {
                    throw new IOException("closed by the client");
                }
                chunkPos = 0;
                chunkLen = count;
            }
            while (chunkPos < chunkLen) {
                byte b = chunk[chunkPos++];
                if (b == '\n') {
                    if (discarding) {
                        discarding = false;
                        continue;
                    }
                    int end = length > 0 && line[length - 1] == '\r' ? length - 1 : length;
                    length = 0;
                    StringBuilder text = new StringBuilder(end);
                    for (int i = 0; i < end; i++) {
                        text.append((char) (line[i] & 0xff));
                    }
                    return text.toString();
                }
                if (discarding) {
                    continue;
                }
                if (length + 1 >= Protocol.MAX_LINE_BYTES) {
                    discarding = true;
                    length = 0;
                    throw new Protocol.BadLineException("line_too_long", 0,
                            "line exceeds " + Protocol.MAX_LINE_BYTES + " bytes");
                }
                line[length++] = b;
            }
            return null;
        }
    }

    /** One queued output line; {@code written} (optional) is counted down once it is out. */
    private static final class Outgoing {
        final byte[] data;
        final CountDownLatch written;

        Outgoing(byte[] data, CountDownLatch written) {
            this.data = data;
            this.written = written;
        }
    }

    /** One connected client: reader loop in its own thread, a writer thread, trials apart. */
    private final class Session extends Thread {
        private final Socket socket;
        private final ArrayBlockingQueue<Outgoing> queue =
                new ArrayBlockingQueue<Outgoing>(SEND_QUEUE_LINES);
        private final AtomicBoolean closed = new AtomicBoolean(false);
        /** Set before a refusal is written: the server may take the next client at once. */
        private volatile boolean ending;
        private final Thread writer;
        /** Start of the socket write in progress (ms), 0 while the writer is not writing. */
        private volatile long writeStartedMs;
        /** The trial this session started, if any (aborted when the session ends). */
        private volatile Trial trial;

        Session(Socket socket) {
            super("pegimp-session");
            setDaemon(true);
            this.socket = socket;
            this.writer = new Thread("pegimp-writer") {
                @Override
                public void run() {
                    writeLoop();
                }
            };
            writer.setDaemon(true);
        }

        void begin() {
            start();
        }

        boolean isClosed() {
            return ending || closed.get();
        }

        @Override
        public void run() {
            String reason = "closed by the client";
            try {
                socket.setTcpNoDelay(true);
                socket.setSendBufferSize(SEND_BUFFER_BYTES);
                socket.setSoTimeout(POLL_MS);
                writer.start();
                LineReader reader = new LineReader(socket.getInputStream());
                String refused = handshake(reader);
                if (refused != null) {
                    ending = true;
                    reason = refused;
                    flushQuietly();
                    return;
                }
                long lastValid = System.currentTimeMillis();
                while (!closed.get() && !stopped) {
                    String line;
                    boolean valid;
                    try {
                        line = reader.next();
                        valid = line != null && handle(line);
                    } catch (Protocol.BadLineException e) {
                        send(Protocol.error(0, e.code, e.getMessage()));
                        line = null;
                        valid = false;
                    }
                    long now = System.currentTimeMillis();
                    if (valid) {
                        lastValid = now;
                    } else if (now - lastValid > config.clientTimeoutMs) {
                        reason = "no valid line from the client for " + config.clientTimeoutMs
                                + " ms";
                        break;
                    }
                    String stall = writeStall(now);
                    if (stall != null) {
                        reason = stall;
                        break;
                    }
                }
            } catch (IOException e) {
                reason = String.valueOf(e.getMessage());
            } finally {
                close(reason);
            }
        }

        private String writeStall(long now) {
            long started = writeStartedMs;
            if (started != 0 && now - started > config.writeTimeoutMs) {
                return "a send blocked for more than " + config.writeTimeoutMs
                        + " ms (the client stopped reading)";
            }
            return null;
        }

        /** Wait (bounded) until the queued lines are written, e.g. a handshake error. */
        private void flushQuietly() {
            CountDownLatch done = new CountDownLatch(1);
            if (!closed.get() && queue.offer(new Outgoing(new byte[0], done))) {
                try {
                    done.await(config.writeTimeoutMs, TimeUnit.MILLISECONDS);
                } catch (InterruptedException e) {
                    Thread.currentThread().interrupt();
                }
            }
        }

        /** Queue a handshake refusal; the session ends (and frees the server) right after. */
        private void refuse(String code, String message) {
            ending = true;
            send(Protocol.error(0, code, message));
        }

        /** Returns null when the client was greeted, else the reason the session ends. */
        private String handshake(LineReader reader) throws IOException {
            long deadline = System.currentTimeMillis() + config.handshakeTimeoutMs;
            String line = null;
            while (line == null) {
                if (stopped) {
                    return "server stopping";
                }
                if (System.currentTimeMillis() > deadline) {
                    refuse("handshake", "no HELLO within "
                            + config.handshakeTimeoutMs + " ms");
                    return "no HELLO within " + config.handshakeTimeoutMs + " ms";
                }
                try {
                    line = reader.next();
                } catch (Protocol.BadLineException e) {
                    refuse("handshake", e.getMessage());
                    return "bad first line";
                }
            }
            for (int i = 0; i < line.length(); i++) {
                char c = line.charAt(i);
                if (c < 0x20 || c > 0x7e) {
                    refuse("handshake", "control or non-ASCII character");
                    return "bad first line";
                }
            }
            String[] fields = line.split(" ", -1);
            if (!fields[0].equals("HELLO") || fields.length < 3 || fields.length > 4) {
                refuse("handshake", "expected HELLO pegimp <version> <secret>");
                return "no HELLO";
            }
            if (!fields[1].equals(Protocol.CLIENT_APP)
                    || !fields[2].equals(Integer.toString(Protocol.VERSION))) {
                refuse("version", "this server speaks " + Protocol.CLIENT_APP
                        + " protocol " + Protocol.VERSION);
                return "unsupported version";
            }
            byte[] offered = fields.length == 4 ? Protocol.asciiBytes(fields[3]) : new byte[0];
            if (!MessageDigest.isEqual(offered, secret)) {
                refuse("auth", "wrong or missing secret");
                log.warn("refused client " + socket.getRemoteSocketAddress()
                        + ": wrong or missing secret");
                return "wrong or missing secret";
            }
            send("WELCOME " + Protocol.token(config.appName) + " " + Protocol.VERSION + " "
                    + robotState() + " " + config.fri.fields());
            log.info("client connected: " + socket.getRemoteSocketAddress());
            return null;
        }

        /** Answer one line; true if it was a valid request (it feeds the watchdog). */
        private boolean handle(String line) {
            try {
                Protocol.Request request = Protocol.parseRequest(line);
                if (request.verb.equals("PING")) {
                    send("PONG " + request.requestId);
                } else if (request.verb.equals("STATUS")) {
                    send("STATUS " + request.requestId + " " + robotState() + " "
                            + config.fri.fields());
                } else if (request.verb.equals("ABORT")) {
                    send("OK " + request.requestId);
                    Trial running = trial;
                    if (running != null && running.spec.requestId == request.runId) {
                        running.flag.raise();
                    }
                } else if (request.verb.equals("RUN")) {
                    startTrial(request.trial);
                }
                return true;
            } catch (Protocol.BadLineException e) {
                send(Protocol.error(e.requestId, e.code, e.getMessage()));
                return e.code.equals("invalid_parameters");
            }
        }

        private void startTrial(Protocol.TrialSpec spec) {
            String halted = haltedReason;
            if (halted != null) {
                send(Protocol.error(spec.requestId, "halted", halted));
                return;
            }
            Trial next = new Trial(spec, this);
            if (!slot.compareAndSet(null, next)) {
                Trial owner = slot.get();
                // A trial whose motion has ended only writes its RESULT and then frees the
                // slot: wait for that (bounded by the write timeout) instead of answering busy.
                if (owner != null && owner.finishing) {
                    owner.awaitRelease(config.writeTimeoutMs + 500);
                }
                if (!slot.compareAndSet(null, next)) {
                    send(Protocol.error(spec.requestId, "busy", "a trial is already running"));
                    return;
                }
            }
            trial = next;
            // Answered here, in request order: nothing of a later line overtakes ACCEPTED.
            send("ACCEPTED " + spec.requestId + " " + spec.trialId);
            if (closed.get()) {
                next.flag.raise();  // the session ended meanwhile: the trial stops at once
            }
            next.start();
        }

        /** Queue a line without blocking; false (and the session closes) when it cannot. */
        boolean send(String line) {
            return enqueue(new Outgoing(ascii(line), null));
        }

        /** Queue a line and wait until it is written (at most the write timeout). */
        boolean sendAndWait(String line) {
            CountDownLatch done = new CountDownLatch(1);
            if (!enqueue(new Outgoing(ascii(line), done))) {
                return false;
            }
            try {
                return done.await(config.writeTimeoutMs + 500, TimeUnit.MILLISECONDS)
                        && !closed.get();
            } catch (InterruptedException e) {
                Thread.currentThread().interrupt();
                return false;
            }
        }

        private boolean enqueue(Outgoing item) {
            if (closed.get()) {
                return false;
            }
            if (!queue.offer(item)) {
                close("send queue full (the client stopped reading)");
                return false;
            }
            return true;
        }

        private void writeLoop() {
            List<Outgoing> batch = new ArrayList<Outgoing>();
            try {
                OutputStream out = socket.getOutputStream();
                byte[] buffer = new byte[WRITE_BATCH_BYTES + Protocol.MAX_LINE_BYTES];
                while (!closed.get()) {
                    Outgoing first = queue.poll(POLL_MS, TimeUnit.MILLISECONDS);
                    if (first == null) {
                        continue;
                    }
                    batch.clear();
                    batch.add(first);
                    int size = first.data.length;
                    System.arraycopy(first.data, 0, buffer, 0, size);
                    Outgoing more;
                    while (size < WRITE_BATCH_BYTES && (more = queue.poll()) != null) {
                        System.arraycopy(more.data, 0, buffer, size, more.data.length);
                        size += more.data.length;
                        batch.add(more);
                    }
                    writeStartedMs = System.currentTimeMillis();
                    out.write(buffer, 0, size);
                    out.flush();
                    writeStartedMs = 0;
                    for (Outgoing item : batch) {
                        if (item.written != null) {
                            item.written.countDown();
                        }
                    }
                }
            } catch (IOException e) {
                close("send failed: " + e.getMessage());
            } catch (InterruptedException e) {
                close("writer interrupted");
            } finally {
                writeStartedMs = 0;
                for (Outgoing item : batch) {
                    if (item.written != null) {
                        item.written.countDown();
                    }
                }
                Outgoing left;
                while ((left = queue.poll()) != null) {
                    if (left.written != null) {
                        left.written.countDown();
                    }
                }
            }
        }

        /** End the session once: abort its trial, close the socket (unblocks both threads). */
        void close(String reason) {
            if (!closed.compareAndSet(false, true)) {
                return;
            }
            Trial running = trial;
            if (running != null) {
                running.flag.raise();
            }
            closeQuietly(socket);
            log.info("client session ended: " + reason);
        }

        void joinQuietly(long millis) {
            try {
                join(millis);
                writer.join(millis);
            } catch (InterruptedException e) {
                Thread.currentThread().interrupt();
            }
        }
    }

    /** One accepted trial; owns the slot from acceptance until its RESULT was written. */
    private final class Trial extends Thread {
        final Protocol.TrialSpec spec;
        final TrialExecutor.AbortFlag flag = new TrialExecutor.AbortFlag();
        private final Session owner;
        /** Set once the executor returned: only the RESULT remains to be written. */
        volatile boolean finishing;
        private final CountDownLatch released = new CountDownLatch(1);

        Trial(Protocol.TrialSpec spec, Session owner) {
            super("pegimp-trial-" + spec.trialId);
            setDaemon(true);
            this.spec = spec;
            this.owner = owner;
        }

        @Override
        public void run() {
            final long[] count = {0};
            TrialExecutor.SampleSink sink = new TrialExecutor.SampleSink() {
                @Override
                public void sample(double tS, double fx, double fy, double fz, double tx,
                                   double ty, double tz, double zM) {
                    if (owner.send(Protocol.sample(spec.requestId, tS, fx, fy, fz, tx, ty, tz,
                            zM))) {
                        count[0]++;
                    }
                }
            };
            try {
                TrialExecutor.Outcome result;
                try {
                    result = executor.execute(spec, sink, flag);
                } catch (Exception e) {
                    log.warn("trial " + spec.trialId + " failed: " + e);
                    finishing = true;
                    owner.sendAndWait(Protocol.error(spec.requestId, "internal",
                            String.valueOf(e)));
                    return;
                }
                finishing = true;
                if ("motion_error".equals(result.breakCondition) && config.haltOnMotionError) {
                    // Before RESULT: a RUN sent on receipt of it is refused already.
                    halt("motion error in trial " + spec.trialId + ": " + result.detail);
                }
                owner.sendAndWait("RESULT " + spec.requestId + " " + result.outcome + " "
                        + Protocol.meas(result.depthM) + " " + Protocol.meas(result.finalZM)
                        + " " + Protocol.num(result.durationS) + " " + count[0] + " "
                        + executor.rotDampingMode() + " " + Protocol.token(result.breakCondition)
                        + (result.detail.length() > 0 ? " " + Protocol.text(result.detail) : ""));
            } finally {
                finishing = true;
                // The only place the slot is freed, and only by its owner.
                slot.compareAndSet(this, null);
                released.countDown();
            }
        }

        void awaitRelease(long millis) {
            try {
                released.await(millis, TimeUnit.MILLISECONDS);
            } catch (InterruptedException e) {
                Thread.currentThread().interrupt();
            }
        }

        void joinQuietly(long millis) {
            try {
                join(millis);
            } catch (InterruptedException e) {
                Thread.currentThread().interrupt();
            }
        }
    }
}
