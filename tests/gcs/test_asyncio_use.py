"""The library as the shore web app will use it: one asyncio loop streaming VehicleState while blocking calls run
in threads (``asyncio.to_thread``), against the simulator process over real UDP. The emergency stop, awaited while
a 500-item upload is in flight, is acknowledged before the upload ends, and the stream shows its effect."""

from __future__ import annotations

import asyncio
import time

from tests.gcs.sim_fixtures import sim_vehicle, square_mission


def test_stream_upload_and_estop_together_from_one_event_loop():
    with sim_vehicle() as (boat, _sim):
        boat.set_mode("MANUAL")
        boat.arm()

        async def app() -> tuple:
            seen = []

            async def stream() -> None:
                async for state in boat.tracker.updates(min_interval_s=0.02):
                    seen.append((state.armed, state.mode))

            streamer = asyncio.create_task(stream())
            progress: list[int] = []
            upload_ended_at: list[float] = []

            def upload_mission():
                try:
                    return boat.missions.upload(square_mission(500), progress=lambda n, _t: progress.append(n))
                finally:
                    upload_ended_at.append(time.monotonic())

            upload = asyncio.create_task(asyncio.to_thread(upload_mission))
            for _ in range(500):  # until the upload is under way (bounded: 10 s)
                if progress and progress[-1] >= 20:
                    break
                await asyncio.sleep(0.02)
            stop_sent_at = time.monotonic()
            report = await asyncio.to_thread(boat.emergency_stop)
            uploaded = await asyncio.wait_for(upload, 30.0)
            # the stop returns only after a HEARTBEAT confirms the disarm (up to 1 s): compare the ACK's own time
            acked_at = stop_sent_at + report.disarm.latency_s if report.disarm.latency_s is not None else None
            upload_done_at_ack = acked_at is None or acked_at >= upload_ended_at[0]
            for _ in range(150):  # until the stream shows the stop (bounded: 3 s)
                if seen and seen[-1] == (False, "HOLD"):
                    break
                await asyncio.sleep(0.02)
            streamer.cancel()
            return report, upload_done_at_ack, uploaded, seen

        report, upload_done_at_ack, uploaded, seen = asyncio.run(app())
    assert report.complete, report.summary()
    assert not upload_done_at_ack  # acknowledged while the upload was still running
    assert uploaded.verified and uploaded.items == 500
    assert (True, "MANUAL") in seen and seen[-1] == (False, "HOLD")
