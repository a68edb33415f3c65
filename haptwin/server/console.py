"""What the console's routes share: the supervisor, a telemetry reader, the obstacles,
the recorder, the study desk, the telemetry stream's hub and the 3D view."""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

from fastapi import (
    HTTPException,
)

from haptwin.control.ipc import commands as cmd
from haptwin.control.ipc.layout import TrialState, field
from haptwin.errors import HaptwinError
from haptwin.runtime.config_file import STREAM_CLIENTS
from haptwin.runtime.supervisor import CommandConflict, CommandRejected, ControlProcessDown
from haptwin.runtime.supervisor_base import Supervisor
from haptwin.server import obstacle_store
from haptwin.server import schemas as s
from haptwin.server.auth import token_matches
from haptwin.server.camera_render import LinkDraw
from haptwin.server.page_visibility import PageVisibility
from haptwin.server.participant_camera import ParticipantCamera, participant_key_matches
from haptwin.server.scene_view import SceneView, view_key_matches
from haptwin.server.state_view import row_state
from haptwin.server.stream_hub import StreamHub
from haptwin.server.study_desk import StudyDesk
from haptwin.study.db import DB_NAME, Database
from haptwin.study.db import resolve as resolve_db
from haptwin.study.recording.data_lock import DataLock, lock_data
from haptwin.study.recording.reconcile import recover_all
from haptwin.study.recording.recorder import TrialRecorder
from haptwin.study.service import StudyService
from haptwin.task.layout import ObstacleConfig, TaskLayout


class Console:
    """What the routes share: the supervisor, a telemetry reader, the obstacle list."""

    def __init__(
        self,
        supervisor: Supervisor,
        token: str,
        view: SceneView | None,
        data_dir: Path | None = None,
        db_path: Path | None = None,
        stream_clients: int = STREAM_CLIENTS,
    ) -> None:
        self.supervisor = supervisor
        self.study: StudyDesk | None = None
        self.recorder: TrialRecorder | None = None
        self.data_lock: DataLock | None = None
        if data_dir is not None:
            db_file = resolve_db(db_path or Path(data_dir) / DB_NAME)
            self.data_lock = lock_data(Path(data_dir), db_file)  # refuses a second console
            try:
                self.database = Database(db_file)
                self.study = StudyDesk(StudyService(self.database), Path(data_dir) / "reports")
                self.study.reconcile(recover_all(Path(data_dir) / "trials"))
            except BaseException:
                self.data_lock.release()
                raise
            self.recorder = TrialRecorder(
                supervisor,
                Path(data_dir) / "trials",
                on_finished=self.study.on_finished,
                on_running=self.study.on_running,
                on_ended=self.study.on_ended,
            ).start()
        self.token = token
        self.view = view
        #: The open pages and which are on screen (their streams say so).
        self.pages = PageVisibility()
        self.reader = supervisor.reader()
        #: The telemetry stream's frames, built once for all its clients.
        self.stream = StreamHub(self.stream_frame, max_clients=stream_clients)
        layout = supervisor.config.sim.scene.layout
        self.obstacles = {
            o.name: s.ObstacleOut(
                name=o.name, x=o.xy[0], y=o.xy[1], radius=o.radius, height=o.height
            )
            for o in layout.obstacles
        }
        self.obstacle_file = Path(data_dir) / obstacle_store.FILE_NAME if data_dir else None
        self.data_dir = Path(data_dir) if data_dir is not None else None
        #: The layout registered since this start (``routes.layout``), for the next start.
        self.registered: TaskLayout | None = None
        self.restore_obstacles()
        self.trials: dict[int, dict] = {}
        self._study_trials: dict[int, dict] = {}
        self.layout = layout
        self.fixture_distance = supervisor.config.coupling.fixture.distance
        lab = getattr(supervisor, "lab", None)
        #: A lab camera's MJPEG address for the participant screen (a real slave's).
        self.camera_url = None if lab is None else lab.camera_url
        real_slave = lab is not None and not lab.slave.simulated
        #: The participant screen's camera (``/participant``), started on its first frame:
        #: a simulated slave's is rendered; a real slave's workspace has the lab's camera.
        self.camera = ParticipantCamera(
            lambda: supervisor.ring.name,
            supervisor.config.sim,
            # a lab's master ring holds the slave as its records reached the master
            delayed_rows=lab is not None,
            link=self._camera_link,
            layout=self.current_layout,
            unavailable=(
                "a real slave's workspace is shown by a camera at its table: name its MJPEG "
                "address in the lab file ([camera] url)"
                if real_slave and self.camera_url is None
                else ""
            ),
        )
        self.refresh_view()

    def stream_frame(self) -> dict:
        """One message of the telemetry stream: the newest row's state, whether the
        control process lives, the trial and the obstacles (``routes.stream``)."""
        row = self.reader.latest()
        message = row_state(row) if row is not None else {}
        message["control_alive"] = self.supervisor.alive
        message["trial"] = self.trial_info(message.get("trial_id", 0))
        message["obstacles"] = [o.model_dump() for o in list(self.obstacles.values())]
        return message

    def trial_info(self, trial_id: int) -> dict | None:
        """What the page shows about control trial ``trial_id``: the console's record of
        it, or for a study trial its study, participant code, condition and repetition."""
        if trial_id in self.trials:
            return self.trials[trial_id]
        study_id = self.study.by_control_id.get(trial_id) if self.study is not None else None
        if study_id is None:
            return self.trials[max(self.trials)] if self.trials else None
        if trial_id not in self._study_trials:
            row = self.study.service.trial(study_id)
            person = self.study.service.participant(row["participant_id"])
            self._study_trials[trial_id] = {
                "id": trial_id,
                "max_time_s": None,
                "study": {
                    "trial_id": study_id,
                    "participant": person["code"],
                    "condition": row["condition"],
                    "repetition": row["repetition"],
                },
            }
        info = self._study_trials[trial_id]
        if info["max_time_s"] is None:  # the limit the control process runs it with
            try:
                status = self.supervisor.send(cmd.GetTrial()).data
            except HaptwinError:
                status = {}
            if status.get("trial_id") == trial_id:
                info["max_time_s"] = status.get("max_time_s") or 0.0  # 0: not known
        return info

    def study_trial_lock(self) -> str | None:
        """Why the study's design may not change now: a study trial is armed or running
        (its condition, weights, fixture and obstacles are the design's); else ``None``."""
        if self.study is None:
            return None
        row = self.reader.latest()
        if row is None or int(field(row, "trial_state")) not in (
            TrialState.ARMED,
            TrialState.RUNNING,
        ):
            return None
        study_id = self.study.by_control_id.get(int(field(row, "trial_id")))
        if study_id is None:
            return None
        state = TrialState(int(field(row, "trial_state"))).label
        return (
            f"study trial {study_id} is {state}: its condition, weights, fixture and "
            "obstacles are the study's design; stop or abort it first"
        )

    def link_settings(self) -> dict | None:
        """The simulated link's settings (``None`` with real arms)."""
        return self.supervisor.link_settings()

    def refuse_during_a_study_trial(self) -> None:
        """409 with the reason while ``study_trial_lock`` holds (a change would be
        recorded as the design's)."""
        reason = self.study_trial_lock()
        if reason is not None:
            logging.getLogger(__name__).warning("refused a design change: %s", reason)
            raise HTTPException(409, detail=reason)

    def move_obstacle(self, name: str, x: float, y: float) -> str | None:
        """Move obstacle ``name`` (from the 3D view); the reason if refused."""
        if name not in self.obstacles:
            return f"no obstacle named {name!r}"
        if (locked := self.study_trial_lock()) is not None:
            return locked
        try:
            self.supervisor.send(cmd.MoveObstacle(name, x, y))
        except HaptwinError as exc:
            return str(exc)
        old = self.obstacles[name]
        self.obstacles[name] = s.ObstacleOut(
            name=name, x=x, y=y, radius=old.radius, height=old.height
        )
        self.refresh_view()
        return None

    def hand_target(self, x: float, y: float, z: float) -> str | None:
        """Pull the master's hand to (x, y, z) in its base frame; the reason if refused."""
        try:
            self.supervisor.send(cmd.SetHandTarget(x, y, z))
        except HaptwinError as exc:
            return str(exc)
        return None

    def restore_obstacles(self) -> None:
        """Put the obstacles saved in the data folder into the control process (one it
        refuses is left out, and logged)."""
        saved = obstacle_store.load(self.obstacle_file) if self.obstacle_file else None
        if saved is None:
            return
        wanted = {o.name: o for o in saved}
        for name in [n for n in self.obstacles if n not in wanted]:
            try:
                self.supervisor.send(cmd.RemoveObstacle(name))
                del self.obstacles[name]
            except HaptwinError as exc:
                logging.getLogger(__name__).warning("saved obstacles: %s stays: %s", name, exc)
        for o in saved:
            op = cmd.MoveObstacle if o.name in self.obstacles else cmd.AddObstacle
            try:
                self.supervisor.send(op(o.name, o.x, o.y, o.radius, o.height))
                self.obstacles[o.name] = o
            except HaptwinError as exc:
                logging.getLogger(__name__).warning("saved obstacle %s left out: %s", o.name, exc)

    def refresh_view(self) -> None:
        """Show the current obstacles and fixture reach in the 3D view and on the
        participant's screen; save them."""
        if self.obstacle_file is not None:
            obstacle_store.save(self.obstacle_file, list(self.obstacles.values()))
        if self.camera.running:
            self.camera.set_layout(self.current_layout())
        if self.view is not None:
            self.view.set_layout(self.current_layout(), self.fixture_distance)

    def current_layout(self) -> TaskLayout:
        """The task's layout with the console's obstacles."""
        obstacles = tuple(
            ObstacleConfig(o.name, (o.x, o.y), o.radius, o.height) for o in self.obstacles.values()
        )
        return dataclasses.replace(self.layout, obstacles=obstacles)

    def _camera_link(self) -> LinkDraw | None:
        """The link the participant's frames pass through (the simulated link's setting)."""
        settings = self.supervisor.link_settings()
        if settings is None:
            return None
        return LinkDraw(
            settings["delay_ms"] / 1e3, settings["jitter_ms"] / 1e3, float(settings["loss"])
        )

    def close(self) -> None:
        """Stop recording (a trial still open is kept, closed as aborted), the stream
        and the view."""
        self.stream.close()
        if self.recorder is not None:
            self.recorder.stop()
            self.recorder = None
        if self.data_lock is not None:
            self.data_lock.release()
            self.data_lock = None
        if self.view is not None:
            self.view.close()
            self.view = None
        self.camera.close()

    def storage(self) -> dict:
        """``{"ok", "error"}``: whether trial logs and the study database are written
        (ends not yet written are tried again first, failed finalisings are queued
        again, and a failed database write is cleared once the disk takes writes)."""
        errors = []
        if self.recorder is not None:
            self.recorder.retry_failed()
            if self.recorder.storage_error:
                errors.append(f"recording: {self.recorder.storage_error}")
        if self.study is not None:
            self.study.flush()
            if self.study.storage_error:
                errors.append(f"study database: {self.study.storage_error}")
            elif self.study.service.db.error and not self.study.service.db.writable():
                errors.append(f"study database: {self.study.service.db.error}")
        return {"ok": not errors, "error": "; ".join(errors)}

    def refuse_unless_recorded(self) -> None:
        """503 with the reason while trial logs or the study database cannot be written
        (``storage``): a trial started now could not be kept. Clears by itself once the
        disk has room again."""
        if self.recorder is None and self.study is None:
            return
        storage = self.storage()
        if not storage["ok"]:
            raise HTTPException(
                503, detail=f"a trial started now could not be recorded: {storage['error']}"
            )

    def check(self, given: str | None) -> bool:
        """Whether ``given`` is the access token (a malformed value is simply not)."""
        return token_matches(given, self.token)

    def check_participant(self, given: str | None) -> bool:
        """Whether ``given`` is the participant screen's key (``participant_key``)."""
        return participant_key_matches(given, self.token)

    def check_view(self, given: str | None) -> bool:
        """Whether ``given`` is the 3D view's key (``scene_view.view_key``)."""
        return view_key_matches(given, self.token)

    def send(self, command: object) -> dict:
        try:
            return self.supervisor.send(command).data
        except CommandConflict as exc:
            raise HTTPException(409, detail=str(exc)) from None
        except CommandRejected as exc:
            raise HTTPException(422, detail=str(exc)) from None
        except ControlProcessDown as exc:
            raise HTTPException(503, detail=str(exc)) from None

    def latest(self) -> dict:
        row = self.reader.latest()
        if row is None:
            raise HTTPException(503, detail="no telemetry yet")
        return row_state(row)
