"""The paper's OCP as a CasADi multiple-shooting NLP (IPOPT), and its derivatives for the KKT fit."""
