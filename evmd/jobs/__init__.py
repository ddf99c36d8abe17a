"""Jobs on disk: a run directory (`evmd run`, `evmd resume`) and prepared start states
(`evmd prepare`)."""
