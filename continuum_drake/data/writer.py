"""Where a ``RosRecorder``'s samples go (docs/data.md): ``SampleWriter`` builds the messages
of each sample and writes them to a rosbag2 folder and/or a live view in this process;
``WriterProcess`` runs one in a forked child, so the loop pays only for sending the values."""

import atexit
import os
import signal as signals_os
from collections.abc import Sequence

from continuum_drake.data import ros_types
from continuum_drake.data.rosbag import RosbagWriter


class SampleWriter:
    """A recorder's samples, in this process: the messages of ``signals`` built from each
    sample and written to a rosbag2 folder and/or a live view (``config``, a
    ``RecordingConfig``), with ``robot_description`` once at t = 0 (on ``topics``' latched
    /robot_description)."""

    def __init__(
        self, config, signals, topics, robot_description, data: dict, origin_ns: int
    ) -> None:
        self.signals, self.origin_ns, self.sinks = signals, origin_ns, []
        self.port = None
        try:  # the server first: a port in use leaves no bag folder behind
            if config.foxglove_port is not None:
                from continuum_drake.data.foxglove_live import FoxgloveLive

                live = FoxgloveLive(topics, config.foxglove_port, config.foxglove_host)
                self.sinks.append(live)
                self.port = live.port
            if config.directory is not None:
                self.sinks.append(
                    RosbagWriter(config.directory, topics, config.split_duration, data)
                )
        except BaseException:
            self.close()
            raise
        if robot_description is not None:  # once, at t = 0 (the live view repeats it)
            message = ros_types.string_message(robot_description)
            for sink in self.sinks:
                sink.write("/robot_description", message, origin_ns)

    def write_sample(self, t: float, values: dict) -> None:
        """Write every signal at simulated time ``t`` [s] from ``values`` (port -> value)."""
        stamp_ns = self.origin_ns + int(round(t * 1e9))
        for signal in self.signals:
            message = signal.message([values[p] for p in signal.ports], stamp_ns)
            for sink in self.sinks:
                sink.write(signal.topic.name, message, stamp_ns)

    def close(self) -> None:
        """Finish the bag and stop the live view."""
        close_all(self.sinks)


def close_all(closables: Sequence) -> None:
    """``close()`` every one of ``closables``, the others still when one raises; then raise
    the first error."""
    errors = []
    for closable in closables:
        try:
            closable.close()
        except Exception as error:
            errors.append(error)
    if errors:
        raise errors[0]


WRITE_TIMEOUT = 60.0
"""How long [s] a recorder waits for its writer process to start or to finish the bag."""


def _portable(error: BaseException) -> BaseException:
    """``error`` if it pickles (to cross the pipe), else a RuntimeError with its type, message
    and the writer's traceback."""
    import pickle
    import traceback

    try:
        pickle.loads(pickle.dumps(error))
        return error
    except Exception:
        where = "".join(traceback.format_exception(error)).strip()
        return RuntimeError(
            f"the recorder's writer process: {type(error).__name__}: {error}\n{where}"
        )


def _serve(connection, recorder_end, make_output) -> None:
    """The writer process: build the ``SampleWriter``, then write every sample received until the
    recorder closes it or its process ends (end of file, or a message torn by its end: the bag
    is finished either way)."""
    recorder_end.close()  # the fork's copy: else the pipe never ends when the recorder dies
    signals_os.signal(
        signals_os.SIGINT, signals_os.SIG_IGN
    )  # Ctrl-C: the recorder's close finishes
    try:  # any core: the recorder's process may be pinned to one (docs/distributed.md)
        os.sched_setaffinity(0, range(os.cpu_count() or 1))
    except (AttributeError, OSError):
        pass
    try:
        output = make_output()
    except BaseException as error:
        connection.send(("error", _portable(error)))
        return
    connection.send(("ready", output.port))
    failure = None
    while True:
        try:
            item = connection.recv()
        except Exception:  # the recorder's process is gone, or its last message is torn
            item = None
        if item is None:
            break
        if failure is None:
            try:
                output.write_sample(*item)
            except Exception as error:  # reported at the next sample; the bag is kept
                failure = error
                connection.send(("error", _portable(error)))
    closing = None
    try:
        output.close()
    except Exception as error:
        closing = _portable(error)
    try:
        connection.send(("closed", closing))
    except OSError:
        pass


def writer_process_possible() -> bool:
    """Whether a recorder may fork its writer process here: not in a daemonic process (a
    ``multiprocessing`` worker may have no children) and not while other Python threads run
    (a fork copies their locks as they are; Meshcat's or LCM's threads, for example)."""
    import multiprocessing
    import threading

    return not multiprocessing.current_process().daemon and threading.active_count() == 1


class WriterProcess:
    """A ``SampleWriter`` in a child process (forked, so the signals need no pickling): the loop
    pays only for reading its ports and sending their values; the messages are built,
    encoded and written on another core. Errors there are raised here, at the next sample or
    at ``close``."""

    def __init__(self, make_output) -> None:  # make_output() -> SampleWriter, in the child
        import multiprocessing

        context = multiprocessing.get_context("fork")
        self._connection, child = context.Pipe()
        self._process = context.Process(
            target=_serve,
            args=(child, self._connection, make_output),
            name="bag-writer",
            daemon=True,
        )
        self._process.start()
        child.close()
        self.closed = False
        try:
            kind, value = self._receive("start")
        except BaseException:
            self._end()
            raise
        if kind == "error":
            self._end()
            raise value
        self.port = value
        atexit.register(self.close)  # a recording nobody closed is still finished at exit

    def _end(self) -> None:
        """Close the pipe and reap the process (killed if it does not end)."""
        self.closed = True
        self._connection.close()
        self._process.join(WRITE_TIMEOUT)
        if self._process.is_alive():
            self._process.kill()
            self._process.join()

    def _ended(self) -> RuntimeError:
        self._process.join(1.0)
        code = self._process.exitcode
        return RuntimeError(
            "the recorder's writer process ended" + ("" if code is None else f" (exit code {code})")
        )

    def _receive(self, what: str):
        if not self._connection.poll(WRITE_TIMEOUT):
            self._process.kill()
            raise RuntimeError(f"the recorder's writer process did not {what} in {WRITE_TIMEOUT} s")
        try:
            return self._connection.recv()
        except EOFError:
            raise self._ended() from None

    def write_sample(self, t: float, values: dict) -> None:
        """Send a sample to the writer; raise an error the writer has reported."""
        if self.closed:
            raise ValueError("the recording is closed")
        if self._connection.poll():
            try:
                kind, value = self._connection.recv()
            except EOFError:
                raise self._ended() from None
            if kind == "error":
                raise value
        # Ctrl-C waits for the message to be whole: a torn one would lose the bag's last file.
        blocked = signals_os.pthread_sigmask(signals_os.SIG_BLOCK, {signals_os.SIGINT})
        try:
            self._connection.send((t, values))
        except OSError:  # a broken pipe: the writer is gone
            raise self._ended() from None
        finally:
            signals_os.pthread_sigmask(signals_os.SIG_SETMASK, blocked)

    def close(self) -> None:
        """Let the writer finish the bag and end (idempotent); raise what it reported."""
        if self.closed:
            return
        atexit.unregister(self.close)
        unreported = None  # a sample's error not yet raised, then the bag's closing error
        try:
            try:
                self._connection.send(None)
            except OSError:  # already gone: what it wrote is all there is
                raise self._ended() from None
            while True:
                kind, value = self._receive("finish the bag")
                if kind in ("error", "closed"):
                    unreported = unreported or value
                if kind == "closed":
                    break
        finally:
            self._end()
        if unreported is not None:
            raise unreported


__all__ = ["WRITE_TIMEOUT", "SampleWriter", "WriterProcess", "close_all", "writer_process_possible"]
