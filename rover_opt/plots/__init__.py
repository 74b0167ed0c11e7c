"""Figures: a rover drawn on its ground, time histories, sensitivities, fronts, the
comparison charts. Plots take models and tables and know no study; matplotlib loads here."""
