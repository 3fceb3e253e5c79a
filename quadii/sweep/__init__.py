"""Monte-Carlo campaigns (``quadii sweep``): specs, batched runs, tables, summaries and plots."""
