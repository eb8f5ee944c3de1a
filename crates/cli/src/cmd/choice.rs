//! Flags whose value names a variant of a library type (`--format csv`, `--arch resnet18`):
//! clap checks the name against a fixed list, shown in `--help` as the possible values with
//! their help, and the type's own `FromStr` makes the value, so the libraries never see clap.

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};

/// A flag's names: `(name, help)`, an empty help for none.
pub type Names = [(&'static str, &'static str)];

/// A value parser that accepts exactly the names of `names` and parses them into `T`.
pub fn one_of<T>(names: &'static Names) -> impl TypedValueParser<Value = T>
where
    T: std::str::FromStr + Clone + Send + Sync + 'static,
    T::Err: std::error::Error + Send + Sync + 'static,
{
    let values = names.iter().map(|&(name, help)| match help {
        "" => PossibleValue::new(name),
        help => PossibleValue::new(name).help(help),
    });
    PossibleValuesParser::new(values).try_map(|s| s.parse::<T>())
}

/// `e` with the flag its value came from as context, when there is one (the libraries name
/// options and fields, the user typed flags).
pub fn with_flag<E>(e: E, flag: Option<String>) -> anyhow::Error
where
    E: std::error::Error + Send + Sync + 'static,
{
    match flag {
        Some(f) => anyhow::Error::new(e).context(f),
        None => e.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::{Arg, Command};

    #[test]
    fn a_listed_name_parses_into_the_library_type() {
        const ARCHS: &Names = &[("pilotnet", ""), ("resnet18", "")];
        let cmd = Command::new("t").arg(Arg::new("arch").long("arch").value_parser(one_of::<
            steerlab_nn::Arch,
        >(
            ARCHS
        )));
        let m = cmd
            .clone()
            .try_get_matches_from(["t", "--arch", "resnet18"])
            .unwrap();
        assert_eq!(
            m.get_one::<steerlab_nn::Arch>("arch"),
            Some(&steerlab_nn::Arch::ResNet18)
        );
        // Not listed (the library would take it, case-insensitively): refused by clap.
        assert!(
            cmd.try_get_matches_from(["t", "--arch", "PilotNet"])
                .is_err()
        );
    }

    /// Every name a flag lists parses into its library type, to a different value each, and
    /// no table is empty: the help and the parser cannot drift apart.
    #[test]
    fn every_listed_name_parses_into_its_own_value() {
        fn check<T>(names: &'static Names)
        where
            T: std::str::FromStr + std::fmt::Debug + PartialEq,
            T::Err: std::fmt::Debug,
        {
            assert!(!names.is_empty());
            let values: Vec<T> = names.iter().map(|(n, _)| n.parse::<T>().unwrap()).collect();
            for (i, v) in values.iter().enumerate() {
                assert!(!values[..i].contains(v), "{:?} listed twice", names[i].0);
            }
        }
        check::<steerlab_nn::Arch>(steerlab_nn::Arch::CHOICES);
        check::<steerlab_nn::Activation>(steerlab_nn::Activation::CHOICES);
        check::<steerlab_nn::PrecisionChoice>(steerlab_nn::PrecisionChoice::CHOICES);
        check::<steerlab_nn::train::AdaptMethod>(steerlab_nn::train::AdaptMethod::CHOICES);
        check::<steerlab_study::Suite>(steerlab_study::Suite::CHOICES);
        check::<steerlab_data::readers::Format>(steerlab_data::readers::Format::CHOICES);
        check::<steerlab_data::readers::Camera>(steerlab_data::readers::Camera::CHOICES);
        use steerlab_data::readers::donkeycar::DonkeyAngle;
        check::<DonkeyAngle>(DonkeyAngle::CHOICES);
        use steerlab_nn::run_folder::Checkpoint;
        check::<Checkpoint>(Checkpoint::CHOICES);
    }
}
