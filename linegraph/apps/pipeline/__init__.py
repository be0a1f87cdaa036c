"""The pipeline every command shares: one loop, one evaluator, one writer, one job.

* :func:`run` -- feed a time-ordered event stream to a backend, with :class:`Hook` s
  (:mod:`.loop`);
* :func:`score` -- XY error against truth after the recording's alignment (:mod:`.evaluate`);
* :func:`write_outputs` -- TUM / JSON / PNG files of a run (:mod:`.outputs`);
* :func:`run_job` -- all of it for one :class:`~linegraph.recording.Recording` (:mod:`.job`).
"""

from linegraph.evaluation.evaluate import Score, score
from linegraph.apps.pipeline.job import JobResult, complete_job, run_job
from linegraph.estimation.loop import Hook, RunResult, feed, run
from linegraph.evaluation.outputs import read_tum, write_outputs, write_tum

__all__ = ["Hook", "JobResult", "RunResult", "complete_job", "Score", "feed", "read_tum", "run", "run_job", "score",
           "write_outputs", "write_tum"]
