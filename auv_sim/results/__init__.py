"""What a run gives, whichever engine or graph made it:

- :mod:`auv_sim.results.record`: :class:`~auv_sim.results.record.RunRecord`, what the
  engines return and what a bag is read back into;
- :mod:`auv_sim.results.summary`: the summary every command prints (errors, events,
  communication, chattering, ...), from a RunRecord only;
- :mod:`auv_sim.results.plots`: the figures, from a RunRecord only;
- :mod:`auv_sim.results.export`: a RunRecord to ``.npz`` / ``.csv``;
- :mod:`auv_sim.results.animate`: a RunRecord to a film of the formation (GIF, MP4);
- :mod:`auv_sim.results.progress`: progress of long work on stderr.
"""
