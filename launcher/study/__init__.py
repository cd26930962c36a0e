"""The Fig. 9 campaign study: the exact model (`campaign`), its Monte Carlo (`campaign_mc`),
the full-protocol flights (`campaign_sim`), and the CSV, JSON and plot (`campaign_report`)."""
