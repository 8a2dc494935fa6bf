//! The named variables that table axes and coefficient terms use. Every name carries
//! its unit; degrees use the aero file's `deg_per_rad` (default 180/pi).

macro_rules! vars {
    ($($v:ident = $name:literal, $arg:literal;)*) => {
        /// A variable of the coefficient build-up.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
        #[repr(usize)]
        pub enum Var { $($v),* }
        impl Var {
            pub const ALL: &'static [Var] = &[$(Var::$v),*];
            pub const COUNT: usize = Self::ALL.len();
            pub fn name(self) -> &'static str { match self { $(Var::$v => $name),* } }
            pub fn from_name(n: &str) -> Option<Var> { Self::ALL.iter().copied().find(|v| v.name() == n) }
            /// Whether a table may be indexed by this variable (alpha-dot may not: the
            /// loads must stay linear in it).
            pub fn is_table_argument(self) -> bool { match self { $(Var::$v => $arg),* } }
        }
    };
}

vars! {
    AlphaRad = "alpha_rad", true;
    AlphaDeg = "alpha_deg", true;
    BetaRad = "beta_rad", true;
    BetaDeg = "beta_deg", true;
    AbsBetaRad = "abs_beta_rad", true;
    AbsBetaDeg = "abs_beta_deg", true;
    SignBeta = "sign_beta", true;
    ElevatorRad = "elevator_rad", true;
    ElevatorDeg = "elevator_deg", true;
    AileronRad = "aileron_rad", true;
    AileronDeg = "aileron_deg", true;
    RudderRad = "rudder_rad", true;
    RudderDeg = "rudder_deg", true;
    Mach = "mach", true;
    AltitudeM = "altitude_m", true;
    AltitudeFt = "altitude_ft", true;
    QbarPa = "qbar_pa", true;
    AirspeedMS = "airspeed_m_s", true;
    // p_hat = p b/(2V), q_hat = q c/(2V), r_hat = r b/(2V)
    PHat = "p_hat", true;
    QHat = "q_hat", true;
    RHat = "r_hat", true;
    // alpha_dot_hat = alpha-dot c/(2V): terms with it form the alpha-dot part of the loads.
    AlphaDotHat = "alpha_dot_hat", false;
}

impl Var {
    pub fn table_argument_names() -> Vec<&'static str> {
        Self::ALL
            .iter()
            .filter(|v| v.is_table_argument())
            .map(|v| v.name())
            .collect()
    }
    pub fn names() -> Vec<&'static str> {
        Self::ALL.iter().map(|v| v.name()).collect()
    }
}
