"""Campaigns: resumable ensembles over a parameter grid, run on Dask distributed (an embedded
LocalCluster by default, an existing scheduler, or SLURM/PBS through dask-jobqueue).

    from evmd.campaign import Campaign
    c = Campaign("camp/", "base.toml", grid={"dynamics.restitution": [0.8, 0.9]}, members=8)
    c.run()                    # or c.run(client=dask.distributed.Client(...))
    c.status()                 # {"done": ..., "running": ..., "failed": ..., "pending": ...}
    c.collect()                # one record per grid point: K_mean, K_sem for every summary key

The campaign directory is the durable truth (docs/campaigns.md): every member is an ordinary
`evmd run` directory; a killed worker, driver or machine costs at most the work since the
member's last checkpoint.
"""

from evmd.campaign.campaign import Campaign, Report
from evmd.campaign.core import (
                                CampaignError,
                                Member,
                                Spec,
                                check_grid,
                                grid_points,
                                member_id,
                                member_seed,
                                point_config,
                                run_member,
)
from evmd.campaign.engine import connect

__all__ = ["Campaign", "CampaignError", "Member", "Report", "Spec", "check_grid", "connect",
           "grid_points", "member_id", "member_seed", "point_config", "run_member"]
