"""Robustness campaigns: thousands of closed-loop runs of the controllers, serially or on Dask.

The runs themselves are pure (:mod:`controller.campaign` says which runs a campaign makes;
:mod:`coaxgcs.campaign.runs` simulates one and measures it with ``coaxgcs sim``'s code). This
package adds the edges: the campaign file (:mod:`~coaxgcs.campaign.spec`), the backends
(:mod:`~coaxgcs.campaign.backends`: serial, a ``LocalCluster`` or any Dask scheduler), the
results on disk (:mod:`~coaxgcs.campaign.store`: parquet parts, resume, ``runs.parquet``), the
summary (:mod:`~coaxgcs.campaign.summary`), plots (:mod:`~coaxgcs.campaign.plots`) and the
progress bar (:mod:`~coaxgcs.campaign.progress`).
"""
