"""The library as the shore web app will use it: one asyncio loop streaming VehicleState while blocking calls run
in threads (``asyncio.to_thread``), against the simulator process over real UDP. The emergency stop, awaited while
a 500-item upload is in flight, is acknowledged before the upload ends, and the stream shows its effect."""

from __future__ import annotations

import asyncio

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
            upload = asyncio.create_task(
                asyncio.to_thread(boat.missions.upload, square_mission(500), progress=lambda n, _t: progress.append(n))
            )
            for _ in range(500):  # until the upload is under way (bounded: 10 s)
                if progress and progress[-1] >= 20:
                    break
                await asyncio.sleep(0.02)
            report = await asyncio.to_thread(boat.emergency_stop)
            upload_done_at_ack = upload.done()
            uploaded = await asyncio.wait_for(upload, 30.0)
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
